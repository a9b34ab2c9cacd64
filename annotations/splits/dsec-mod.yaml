# The DSEC-MOD split (Zhou et al., RENet): sequence -> frames and moving-object tubes, as published.
name: dsec-mod
train:
  zurich_city_00_a: {frames: 937, tubes: 38}
  zurich_city_00_b: {frames: 1461, tubes: 121}
  zurich_city_01_c: {frames: 975, tubes: 36}
  zurich_city_01_d: {frames: 793, tubes: 62}
  zurich_city_01_e: {frames: 1989, tubes: 82}
  zurich_city_04_b: {frames: 267, tubes: 13}
  zurich_city_04_c: {frames: 1179, tubes: 36}
  zurich_city_04_d: {frames: 955, tubes: 54}
  zurich_city_04_e: {frames: 267, tubes: 11}
  zurich_city_04_f: {frames: 857, tubes: 90}
  zurich_city_09_e: {frames: 815, tubes: 33}
test:
  zurich_city_09_b: {frames: 365, tubes: 22}
  zurich_city_13_a: {frames: 377, tubes: 12}
  zurich_city_13_b: {frames: 313, tubes: 6}
  zurich_city_14_b: {frames: 575, tubes: 35}
  zurich_city_14_c: {frames: 1189, tubes: 47}
