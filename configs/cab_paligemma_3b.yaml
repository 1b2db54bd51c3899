# CaB (When+How, How-ON) on paligemma-3b-pt-224
model:
  backbone:
    type: paligemma-3b-pt-224      # google/paligemma-3b-pt-224: local folder or hub id below
    pretrained: google/paligemma-3b-pt-224
  completion:
    type: bpt                      # CaB: Boundary-Phase Token posterior
    K: 20                          # BPT window radius (|Y| = 20)
    how_on: true                   # CaB-How: actions condition on the same-step BPT token
  num_frames: 4                    # F stacked frames (20 Hz, contiguous)
  chunk_len: 6                     # C=6 action steps per training example
  inference_chunk_len: 4           # policy runs every 4 steps and executes a 4-step chunk
seed: 7
