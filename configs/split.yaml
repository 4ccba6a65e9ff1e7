# Fixed train/test split of the Tang et al. sequences (../shared/dance_dataset), per style.
# About 15 % of each style with more than one sequence is held out, drawn once with
# numpy.random.default_rng(2026) among the sequences that have audio (the evaluation needs music);
# tango has a single sequence (DANCE_T_5), which stays in training. Used by `mdot train` and by evaluation.
# waltz 32 (28 with audio) -> 5 held out; rumba 6 -> 1; cha-cha 5 (4 with audio) -> 1; tango 1 -> 0.
train:
  waltz: [DANCE_W_2, DANCE_W_3, DANCE_W_4, DANCE_W_5, DANCE_W_7, DANCE_W_8, DANCE_W_9, DANCE_W_10, DANCE_W_11, DANCE_W_12, DANCE_W_13, DANCE_W_15, DANCE_W_16, DANCE_W_17, DANCE_W_18, DANCE_W_19, DANCE_W_20, DANCE_W_21, DANCE_W_23, DANCE_W_24, DANCE_W_26, DANCE_W_27, DANCE_W_28, DANCE_W_29, DANCE_W_30, DANCE_W_31, DANCE_W_32]
  tango: [DANCE_T_5]
  cha-cha: [DANCE_C_2, DANCE_C_6, DANCE_C_7, DANCE_C_9]
  rumba: [DANCE_R_2, DANCE_R_3, DANCE_R_4, DANCE_R_5, DANCE_R_8]
test:
  waltz: [DANCE_W_1, DANCE_W_6, DANCE_W_14, DANCE_W_22, DANCE_W_25]
  tango: []
  cha-cha: [DANCE_C_4]
  rumba: [DANCE_R_7]
