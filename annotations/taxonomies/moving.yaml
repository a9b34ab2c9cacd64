# The DSEC-MOD release's annotation pickle is class-agnostic: one class, 'Moving'.
name: moving
description: DSEC-MOD release (DSEC-GT.pkl), a single class
classes:
  - {id: 0, name: Moving, color: [255, 80, 0]}
