# Material transformation mid-flight: the falling knife turns into a liquid in the air and
# splashes over the jelly; the rubber duck turns to stone before it lands and hits the floor
# as one rigid body (with the momentum it had).
# The knife's new stiffness is set together with its material (at once), so the steel's
# 2e11 Pa never enters the shared stiffness bound as a fluid (rigid particles are not counted).
keyframes:
  - t: 0.08
    target: knife
    set: {material: fluid, E: 2.0e5, nu: 0.3, rho: 1000}
  - t: 0.1
    target: duck
    set: {material: rigid, rho: 2500}
