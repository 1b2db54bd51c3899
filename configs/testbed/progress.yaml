# Testbed study (issue 11), Table 1 row "Progress": the six configs of this folder share the backbone,
# data, steps and seed and differ only in model.completion (tests/test_testbed_configs.py).
model:
  backbone:
    type: paligemma-tiny           # seeded random-init PaliGemma, built in code (no weights, no network)
    init_seed: 0
  completion:
    type: progress                 # step-to-event regression (STG), pre-event only
    horizon: 200
    score_radius: 20
  freeze_vision: true             # paper default; issue 11 picks frozen or trained by a dev E1 comparison
  num_frames: 4                    # F stacked frames (20 Hz, contiguous)
  chunk_len: 6                     # C=6 action steps per training example
  inference_chunk_len: 4           # policy runs every 4 steps and executes a 4-step chunk
seed: 7                            # data order, instruction choice, jitter, scheduled sampling
max_steps: 1500                    # starting point measured in issue 11 (the study may override, same for all six)
global_batch_size: 16
per_device_batch_size: 8           # 2 ranks x 8 x 1 accumulation on the 2-core lab machine
save_interval: 500
log_interval: 25
optimizer:
  type: adamw
  lr: 0.0003                       # random init: the demo's rate (the paper's 2e-5 is for a pretrained 3B)
data:
  num_workers: 1
