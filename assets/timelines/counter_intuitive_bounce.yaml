# A counter-intuitive bounce: the knife hits the soft jelly and, instead of sinking in,
# springs back up higher than it fell, while gravity weakens for a moment of hang time.
keyframes:
  - when: {contact: jelly}
    target: knife
    impulse: [0.0, 0.0, 2.5]
  - when: {contact: ground}       # the duck bounces off the floor as if it were a trampoline
    target: duck
    impulse: [0.0, 0.0, 1.8]
  - t: [0.6, 1.2]                 # low gravity while everything is in the air
    gravity: [0.0, 0.0, -3.0]
