# IKEA ASM Lack Side Table (reference paper, Table I). Action ids are IKEA ASM class ids (classes.txt);
# every other class of the dataset maps to the null action 0.
name: lack_side_table
title: Lack Side Table
dataset: ikea_asm
dataset_task: Lack_Side_Table
fps: 25
actions:
  0: "NA"
  7: "flip table"
  21: "pick up leg"
  31: "spin leg"
steps: [0, 21, 31, 21, 31, 21, 31, 21, 31, 7, 0]
