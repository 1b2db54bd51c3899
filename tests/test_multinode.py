"""Multi-node launch on one machine: two torchrun invocations as two "nodes" (c10d rendezvous on 127.0.0.1,
one process each) take the same steps as one node with two processes, plain FSDP and HSDP (one replica
per node); and a shard folder served over HTTP trains the same examples as the local folder, read by
byte range.

What a real cluster adds (NCCL, a network between nodes, a shared filesystem for the run dir) is in
the README's multi-node section; what this checks is our side of it: rank/world from torchrun's
rendezvous, the mesh over nodes, and that nothing in the loop assumes one node.
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest

from prismatic_cab.data.dataset import CropDataset
from prismatic_cab.models.text import ByteTokenizer

ROOT = Path(__file__).parents[1]
TRAIN = ROOT / "vla_scripts" / "train.py"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "GLOO_SOCKET_IFNAME": "lo",
       "PYTHONFAULTHANDLER": "1"}  # a worker that aborts dumps its Python stacks
TIMEOUT_S = 300


def train_args(shards, run_dir, **overrides) -> list[str]:
    args = {"config_path": str(ROOT / "configs" / "cab_tiny.yaml"), "data_root": str(shards), "run_dir": str(run_dir),
            "max_steps": 3, "global_batch_size": 4, "per_device_batch_size": 1, "save_interval": 0,
            "data.num_workers": 0, "optimizer.lr": 1e-3, "optimizer.warmup_ratio": 0.0, **overrides}
    return [x for k, v in args.items() for x in (f"--{k}", str(v))]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def losses(run_dir) -> list[float]:
    return [json.loads(line)["loss"] for line in (Path(run_dir) / "metrics.jsonl").read_text().splitlines()]


def one_node(shards, run_dir, **overrides) -> None:
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", str(TRAIN),
           *train_args(shards, run_dir, **overrides)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=ROOT, timeout=TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-3000:]


def two_nodes(shards, run_dir, run_id: str, **overrides) -> None:
    """Two torchrun agents, one process each, meeting at a c10d rendezvous on 127.0.0.1 (both share run_dir)."""
    endpoint = f"127.0.0.1:{free_port()}"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes", "2", "--nproc_per_node", "1",
           "--rdzv_backend", "c10d", "--rdzv_endpoint", endpoint, "--rdzv_id", run_id, "--max_restarts", "0",
           "--local_addr", "127.0.0.1", str(TRAIN), *train_args(shards, run_dir, **overrides)]
    nodes = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
             for _ in range(2)]
    try:
        outputs = [node.communicate(timeout=TIMEOUT_S) for node in nodes]
    finally:
        for node in nodes:
            if node.poll() is None:
                node.kill()
    codes = [node.returncode for node in nodes]
    assert codes == [0, 0], "\n".join(f"--- node {i} (exit {code}) ---\n{_ends(err)}"
                                       for i, (code, (_, err)) in enumerate(zip(codes, outputs)))


def _ends(text: str, head: int = 2000, tail: int = 3000) -> str:
    """A worker's first lines (what it did) and last lines (how it ended; torchrun's summary is ~2,500 chars)."""
    return text if len(text) <= head + tail else f"{text[:head]}\n[...]\n{text[-tail:]}"


def test_two_nodes_take_the_same_steps_as_one_node(demo_shards, tmp_path):
    one_node(demo_shards, tmp_path / "one_node")
    reference = losses(tmp_path / "one_node")
    two_nodes(demo_shards, tmp_path / "two_nodes", "fsdp")
    assert losses(tmp_path / "two_nodes") == reference  # same ranks, same math: bit-identical
    two_nodes(demo_shards, tmp_path / "hsdp", "hsdp", replicate_degree=2)  # a replica per node, sharded within
    hsdp = losses(tmp_path / "hsdp")
    assert len(hsdp) == len(reference) == 3
    for a, b in zip(hsdp, reference):
        assert abs(a - b) <= 1e-5 * abs(b)


# --- shards over HTTP -----------------------------------------------------------------------------------
class RangeHandler(BaseHTTPRequestHandler):
    """Static files from ``server.root`` with ``Range: bytes=a-b`` support (206), recording every request."""

    def do_HEAD(self) -> None:
        self._serve(body=False)

    def do_GET(self) -> None:
        self._serve(body=True)

    def _serve(self, body: bool) -> None:
        path = Path(self.server.root) / unquote(urlparse(self.path).path).lstrip("/")
        if not path.is_file():
            self.send_error(404)
            return
        size = path.stat().st_size
        match = re.fullmatch(r"bytes=(\d+)-(\d*)", self.headers.get("Range", ""))
        start, end = (int(match[1]), min(int(match[2]) if match[2] else size - 1, size - 1)) if match else (0, size - 1)
        self.server.requests.append((self.command, path.name, self.headers.get("Range"), end - start + 1))
        self.send_response(206 if match else 200)
        if match:
            self.send_header("Content-Range", f"bytes {start}-{end}/{size}")
        self.send_header("Content-Length", str(end - start + 1))
        self.send_header("Accept-Ranges", "bytes")
        self.end_headers()
        if body:
            with open(path, "rb") as f:
                f.seek(start)
                self.wfile.write(f.read(end - start + 1))

    def log_message(self, *args) -> None:
        pass


@pytest.fixture
def http_shards(demo_shards):
    """The demo shard folder on http://127.0.0.1:<port>/; the server stops after the test or after 120 s."""
    server = ThreadingHTTPServer(("127.0.0.1", 0), RangeHandler)
    server.root, server.requests = str(demo_shards), []
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    watchdog = threading.Timer(120, server.shutdown)  # bounded even if the test hangs
    watchdog.daemon = True
    watchdog.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}", server
    finally:
        watchdog.cancel()
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


def dataset(root) -> CropDataset:
    return CropDataset(root, "train", ByteTokenizer(), num_frames=4, chunk_len=6, bpt_window=20, max_text_len=32,
                       frame_size=224, seed=7)


def test_a_shard_folder_over_http_reads_the_same_examples_by_byte_range(demo_shards, http_shards):
    url, server = http_shards
    local, remote = dataset(demo_shards), dataset(url)
    assert len(remote) == len(local) > 0
    picks = np.linspace(0, len(local) - 1, 6).astype(int)
    for i in picks:
        a, b = local[int(i)], remote[int(i)]
        assert a.keys() == b.keys()
        for key in a:
            assert np.array_equal(np.asarray(a[key]), np.asarray(b[key])), key
    tar_reads = [r for r in server.requests if r[1].endswith(".tar") and r[0] == "GET"]
    assert tar_reads and all(r[2] is not None for r in tar_reads)  # every tar read is a range request
    tar_bytes = sum(p.stat().st_size for p in Path(demo_shards).glob("*.tar"))
    assert sum(r[3] for r in tar_reads) < tar_bytes  # six examples, never a whole shard


def test_a_missing_remote_folder_names_the_manifest(http_shards):
    url, _ = http_shards
    with pytest.raises(FileNotFoundError, match="no manifest.json"):
        dataset(url + "/nowhere")
