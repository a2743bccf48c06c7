# Liquefy upon collision: the falling knife hits the jelly cube and the jelly melts at once
# (material swaps are immediate) while its stiffness drains away over a few frames (tau).
# Event keyframe: fires the first solver step the jelly touches the knife.
keyframes:
  - when: {contact: knife}
    target: jelly
    set: {material: fluid, E: 2.0e3}
    tau: 0.05
