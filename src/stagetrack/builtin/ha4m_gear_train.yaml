# HA4M epicyclic gear train (reference paper, Table I). Action ids are HA4M's label ids.
name: ha4m_gear_train
title: HA4M Gear Train
dataset: ha4m
fps: 30
actions:
  0: "N/A"
  1: "PP Carrier"
  2: "PP Gear Bearing"
  3: "PP Planet Gear"
  4: "PP Carrier Shaft"
  5: "PP Sun Shaft"
  6: "PP Sun Gear"
  7: "PP Sun Gear Bearing"
  8: "PP Ring Bearing"
  9: "PP Block 2 on Block 1"
  10: "PP Cover"
  11: "PP Screw"
  12: "PP Allen Key, Turn Screws"
steps: [0, 1, 2, 2, 2, 3, 3, 3, 4, 5, 6, 7, 8, 9, 10, 11, 11, 12, 0]
