# IKEA ASM Lack TV Bench (reference paper, Table I). Action ids are IKEA ASM class ids (classes.txt);
# every other class of the dataset maps to the null action 0.
name: lack_tv_bench
title: Lack TV Bench
dataset: ikea_asm
dataset_task: Lack_TV_Bench
fps: 25
actions:
  0: "NA"
  5: "attach shelf to table"
  7: "flip table"
  21: "pick up leg"
  23: "pick up shelf"
  31: "spin leg"
steps: [0, 21, 31, 21, 31, 21, 31, 21, 31, 7, 23, 5, 0]
