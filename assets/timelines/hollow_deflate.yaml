# Hollowing / deflating: the jelly's interior (the fill particles) loses its density and its
# stiffness together, so its wave speed - and with it the shared stiffness bound - is unchanged
# (E/rho stays the same); the skin, now carrying itself, sags and folds over the next second.
keyframes:
  - t: 0.4
    target: jelly
    region: interior
    set: {rho: 1.0, E: 10.0}
    tau: 0.15
  - t: 0.4                        # the skin softens a little too, so the cube visibly deflates
    target: jelly
    region: surface
    set: {E: 3.0e3}
    tau: 0.3
