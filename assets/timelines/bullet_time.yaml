# Bullet time: the knife freezes mid-air on its way down and hangs there while the duck keeps
# falling and sliding and the sand is blown sideways; then time resumes for the knife.
keyframes:
  - t: [0.1, 1.0]
    target: knife
    pinned: true
  - t: 0.25
    target: sand
    region: surface
    impulse: [0.6, 0.3, 0.8]
  - t: [0.25, 0.7]                # a gust of wind over the heap
    target: sand
    acceleration: [3.0, 0.0, 0.0]
