# Collapse upon landing: the rubber duck falls, and the moment it touches the ground it turns
# into sand and slumps into a heap (it keeps sliding with its momentum).
keyframes:
  - when: {contact: ground}
    target: duck
    set: {material: sand}
