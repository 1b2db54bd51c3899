# Signed-distance regression baseline on tiny random-init PaliGemma (CPU, seconds)
model:
  backbone:
    type: paligemma-tiny           # seeded random-init PaliGemma, built in code (no weights, no network)
    init_seed: 0
  completion:
    type: signed-distance          # signed distance regression clip(t - t*, -D, D)
    horizon: 200
    score_radius: 20               # R: score = max(0, R - |predicted d|)
  num_frames: 4                    # F stacked frames (20 Hz, contiguous)
  chunk_len: 6                     # C=6 action steps per training example
  inference_chunk_len: 4           # policy runs every 4 steps and executes a 4-step chunk
seed: 7
