"""PyTorch anchor for `appl bench`'s update_steps_per_s: the same discrete APPLE update.

MLP 721 -> 128 -> 128 -> 7*3 (ReLU), cross-entropy on the chosen set's 3 logits, Adam,
random data, one thread. Usage: python3 bench/pytorch_update.py [batch] [seconds]
"""
import sys
import time

import torch

torch.set_num_threads(1)
batch = int(sys.argv[1]) if len(sys.argv) > 1 else 128
seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 3.0
sets, levels = 7, 3
net = torch.nn.Sequential(
    torch.nn.Linear(721, 128), torch.nn.ReLU(),
    torch.nn.Linear(128, 128), torch.nn.ReLU(),
    torch.nn.Linear(128, sets * levels),
)
opt = torch.optim.Adam(net.parameters(), lr=1e-3)
# Fresh batches, as in training (one repeated batch is memorised and its gradients go subnormal).
batches = [(torch.rand(batch, 721) - 0.5, torch.randint(0, sets, (batch,)), torch.randint(0, levels, (batch,)))
           for _ in range(32)]


def step(i):
    x, chosen, target = batches[i % len(batches)]
    out = net(x).view(batch, sets, levels)
    logits = out[torch.arange(batch), chosen]
    loss = torch.nn.functional.cross_entropy(logits, target)
    opt.zero_grad()
    loss.backward()
    opt.step()


for i in range(10):
    step(i)
n, t0 = 0, time.perf_counter()
while time.perf_counter() - t0 < seconds:
    step(n)
    n += 1
print(f"pytorch {torch.__version__} discrete update, batch {batch}: {n / (time.perf_counter() - t0):.1f} steps/s")
