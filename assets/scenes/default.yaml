# The bundled default scene: a knife falls onto a jelly cube beside a rubber duck and a heap of sand.
# The knife's values are given; the jelly is fully predicted from its prompts. The duck and the sand
# give E (and the duck nu) and leave material and density to the predictor: their handbook
# stiffness (rubber ~1e7 Pa at nu 0.48, sand ~1e8 Pa) has wave speeds of 250-450 m/s, and the
# shared wave-speed bound at c_max = 30 m/s would then scale every E, the jelly's too, by ~0.004.
# Remove those E/nu values and set sim.bound: clamp (each particle bounded on its own: the jelly
# keeps its E), or raise sim.c_max (slower), to simulate handbook stiffness.
objects:
  - name: knife
    mesh: ../meshes/knife.glb
    prompt: a kitchen knife with a stainless steel blade and a wooden handle
    parts:
      blade: {prompt: a stainless steel blade, material: rigid, E: 2.0e11, nu: 0.29, rho: 7850}
      handle: {prompt: an oak handle, material: rigid, E: 1.1e10, nu: 0.35, rho: 750}
    position: [0.0, 0.0, 0.32]
    rotation: [0, 20, 30]
    friction: 0.4
  - name: jelly
    mesh: ../meshes/jelly.glb
    prompt: a wobbly strawberry jelly cube
    parts:
      body: a soft gelatin jelly
    position: [0.0, 0.0, 0.061]
    friction: 0.6
  - name: duck
    mesh: ../meshes/duck.glb
    prompt: a yellow rubber duck
    parts:
      body: {prompt: a soft rubber body, E: 3.0e5, nu: 0.4}
      head: {prompt: a soft rubber head, E: 3.0e5, nu: 0.4}
      beak: a hard plastic beak
    position: [0.24, 0.12, 0.16]
    velocity: [-0.5, 0.0, 0.0]
    friction: 0.5
  - name: sand
    mesh: ../meshes/sand_heap.glb
    prompt: a heap of dry sand
    parts:
      heap: {prompt: dry fine sand, E: 1.0e6}
    position: [-0.24, -0.06, 0.0]
    friction: 0.5
sim:
  duration: 2.0
  fps: 24
  grid: 64
  gravity: [0, 0, -9.81]
  ground: true
  c_max: 30.0
  # each particle bounded by its own wave speed: a part made stiff on the timeline (the duck's
  # hard plastic beak turned to sand in collapse_on_landing) does not soften the jelly and the heap
  bound: clamp
  seed: 0
camera:
  position: [0.9, -0.9, 0.6]
  look_at: [0.0, 0.0, 0.08]
  fov: 40
