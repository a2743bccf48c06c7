# The bundled default scene: a knife falls onto a jelly cube beside a rubber duck and a heap of sand.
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
      body: a soft rubber body
      head: a soft rubber head
      beak: a hard plastic beak
    position: [0.24, 0.12, 0.16]
    velocity: [-0.5, 0.0, 0.0]
    friction: 0.5
  - name: sand
    mesh: ../meshes/sand_heap.glb
    prompt: a heap of dry sand
    parts:
      heap: dry fine sand
    position: [-0.24, -0.06, 0.0]
    friction: 0.5
sim:
  duration: 2.0
  fps: 24
  grid: 64
  gravity: [0, 0, -9.81]
  ground: true
  c_max: 30.0
  seed: 0
camera:
  position: [0.9, -0.9, 0.6]
  look_at: [0.0, 0.0, 0.08]
  fov: 40
