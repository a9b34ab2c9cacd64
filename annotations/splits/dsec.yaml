# DSEC's own split (Gehrig et al. 2021): which sequences the download server keeps under train/ and under test/.
# `dsecmod download` builds each sequence's URLs from it (<base>/<part>/<seq>/<seq>_<file>). DSEC-MOD's split
# (dsec-mod.yaml) differs: four of its five test sequences are DSEC test sequences, zurich_city_09_b a DSEC train one.
name: dsec
train: [interlaken_00_c, interlaken_00_d, interlaken_00_e, interlaken_00_f, interlaken_00_g, thun_00_a,
        zurich_city_00_a, zurich_city_00_b, zurich_city_01_a, zurich_city_01_b, zurich_city_01_c, zurich_city_01_d,
        zurich_city_01_e, zurich_city_01_f, zurich_city_02_a, zurich_city_02_b, zurich_city_02_c, zurich_city_02_d,
        zurich_city_02_e, zurich_city_03_a, zurich_city_04_a, zurich_city_04_b, zurich_city_04_c, zurich_city_04_d,
        zurich_city_04_e, zurich_city_04_f, zurich_city_05_a, zurich_city_05_b, zurich_city_06_a, zurich_city_07_a,
        zurich_city_08_a, zurich_city_09_a, zurich_city_09_b, zurich_city_09_c, zurich_city_09_d, zurich_city_09_e,
        zurich_city_10_a, zurich_city_10_b, zurich_city_11_a, zurich_city_11_b, zurich_city_11_c]
test: [interlaken_00_a, interlaken_00_b, interlaken_01_a, thun_01_a, thun_01_b, zurich_city_12_a, zurich_city_13_a,
       zurich_city_13_b, zurich_city_14_a, zurich_city_14_b, zurich_city_14_c, zurich_city_15_a]
