name: demo
recordings:
  - {id: rec-0, role: wild, path: raw/rec-0.npy}
  - {id: rec-1, role: wild, path: raw/rec-1.npy}
  - {id: rec-2, role: wild, path: raw/rec-2.npy}
  - {id: scene-0, role: scene, path: raw/scene-0.npy}
