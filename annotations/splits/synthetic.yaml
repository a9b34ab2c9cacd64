# Synthetic sequences (dsecmod synth): the README demo's synth_day trains and synth_night tests; any other name
# goes by its ending, `*_test` to test and `*_train` to train (e.g. synth_day_train, synth_night_test).
name: synthetic
train: [synth_day]
test: [synth_night]
patterns:
  - {match: "*_test", split: test}
  - {match: "*_train", split: train}
