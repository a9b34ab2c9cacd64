# Illumination (day | twilight | night) of DSEC sequences, where a published source states it.
# The DSEC-MOD paper reports results per illumination but names no sequence's; DSEC's own pages give none either.
# So no DSEC-MOD sequence is listed yet: add a sequence here only with its source. Synthetic sequences carry
# their illumination in synth.yaml, which `sequence_illumination` reads.
sequences: {}
