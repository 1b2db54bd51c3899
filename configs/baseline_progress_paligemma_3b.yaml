# Progress regression (STG) baseline on paligemma-3b-pt-224
model:
  backbone:
    type: paligemma-3b-pt-224      # google/paligemma-3b-pt-224: local folder or hub id below
    pretrained: google/paligemma-3b-pt-224
  completion:
    type: progress                 # step-to-event regression (STG), pre-event only
    horizon: 200                   # D: regression clip in steps
    score_radius: 20               # R: score = max(0, R - predicted steps-to-event)
  num_frames: 4                    # F stacked frames (20 Hz, contiguous)
  chunk_len: 6                     # C=6 action steps per training example
  inference_chunk_len: 4           # policy runs every 4 steps and executes a 4-step chunk
seed: 7
# Training recipe of the paper (Appendix "Training specification"); launch with torchrun
optimizer:
  type: adamw                      # adamw | adafactor | apollo | apollo-mini (--optimizer.type)
  lr: 2.0e-5
  weight_decay: 0.1
  warmup_ratio: 0.03               # cosine schedule with linear warmup
  max_grad_norm: 1.0
global_batch_size: 128             # over all GPUs and gradient accumulation
per_device_batch_size: 4
precision: auto                    # bf16 params + fp32 reduce on CUDA
