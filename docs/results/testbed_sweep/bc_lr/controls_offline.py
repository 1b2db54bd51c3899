import json, sys
from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.models.text import ByteTokenizer
from prismatic_cab.training.dev_pass import action_controls, dev_example_indices
root, n, seed = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
ds = CropDataset(root, "all", ByteTokenizer(), 4, 6, 20, 48, 224, seed=seed)
idx = dev_example_indices(len(ds), n, seed)
print(json.dumps({"dev_shards": root, "dev_examples": len(idx), **action_controls(ds, idx)}))
