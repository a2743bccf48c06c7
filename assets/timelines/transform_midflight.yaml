# Material transformation mid-flight: the falling knife turns into a liquid in the air and
# splashes onto the jelly; the duck turns into soft clay before it lands and stays squashed.
# The knife's new stiffness is set together with its material (at once), so the steel's
# 2e11 Pa never enters the shared stiffness bound as a fluid.
keyframes:
  - t: 0.08
    target: knife
    set: {material: fluid, E: 2.0e5, nu: 0.3, rho: 1000}
  - t: 0.1
    target: duck
    set: {material: plastic, E: 3.0e4}
    tau: 0.02
