# Laid over config/smoke.yaml for the smoke tables' bit-identity check (tests/bit_identity.py):
# every EBP-family variant states cvae_q_z: prior, the default at the baseline commit fa1b39f,
# so that the default's change back to encoder (73438bc, made on purpose by another issue) does
# not read as a mismatch. Snakemake merges the two files key by key:
#
#   snakemake all --cores 1 --configfile config/smoke.yaml tests/bit_identity_smoke.yaml
variants:
  ebp_ddpg: {set: {cvae_q_z: prior}}
  ebp: {set: {cvae_q_z: prior}}
  ebp-alpha0.05: {set: {cvae_q_z: prior}}
  ebp-alpha0.09: {set: {cvae_q_z: prior}}
  ebp-alpha0.13: {set: {cvae_q_z: prior}}
  ebp-cvae: {set: {cvae_q_z: prior}}
  ebp-H1: {set: {cvae_q_z: prior}}
  ebp-H5: {set: {cvae_q_z: prior}}
  ebp-H40: {set: {cvae_q_z: prior}}
  ebp-mu0.5: {set: {cvae_q_z: prior}}
  ebp-mu1.5: {set: {cvae_q_z: prior}}
  ebp-nopgc: {set: {cvae_q_z: prior}}
  ebp-decay0.93: {set: {cvae_q_z: prior}}
  ebp-decay0.95: {set: {cvae_q_z: prior}}
  ebp-decay0.99: {set: {cvae_q_z: prior}}
  ebp-noise0.01: {set: {cvae_q_z: prior}}
  ebp-noise0.05: {set: {cvae_q_z: prior}}
  ebp-noise0.1: {set: {cvae_q_z: prior}}
  ebp-kl: {set: {cvae_q_z: prior}}
