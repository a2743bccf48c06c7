# A counter-intuitive bounce: the knife hits the soft jelly and, instead of sinking in, is
# flung back up higher than it fell; the rubber duck bounces off the floor as if it were a
# trampoline; and gravity weakens for a while, so both hang in the air.
keyframes:
  - when: {contact: jelly}
    target: knife
    impulse: [0.0, 0.0, 4.5]
  - when: {contact: ground}
    target: duck
    impulse: [0.0, 0.0, 3.5]
  - t: [0.3, 1.2]                 # low gravity while everything is in the air
    gravity: [0.0, 0.0, -2.5]
