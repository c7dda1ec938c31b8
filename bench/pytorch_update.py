"""PyTorch CPU anchor for `appl bench`'s learner updates: the same three updates on the same
networks, batch, losses and optimisers as crates/appl-learn, one thread, random data.

  disc  discrete APPLE (discrete.rs): MLP 721 -> 128 -> 128 -> 7*3 (ReLU), cross-entropy on the
        chosen set's 3 logits, Adam 1e-3.
  cont  continuous APPLE (continuous.rs), 3 feedback levels as `appl bench` measures it:
        critic 729 -> 128 -> 128 -> 3, cross-entropy on the applied theta, Adam 1e-3; actor
        721 -> 128 -> 128 -> 2*8, tanh-squashed Gaussian with CleanRL's bounded log sigma, loss
        mean(alpha log pi - E[F(x, theta~)]) through the updated critic, Adam 3e-4; log alpha
        toward entropy -8, Adam 3e-3.
  td3   APPLR's TD3 (td3.rs, Td3Config::default()): actor 721 -> 512 -> 512 -> 8 (tanh), twin
        critics 729 -> 512 -> 512 -> 1, target copies, target noise 0.2 clipped at 0.5, critic
        Adam 2e-5 (both critics), actor Adam 1e-5 every 2nd step, then Polyak tau = 0.005.

Each backward pass asks only for the gradients its optimiser uses (`backward(inputs=...)`), as
the Rust updates do. Usage:
  python3 bench/pytorch_update.py [--batch 128] [--seconds 3] [--repeats 1] [--only disc,cont,td3] [--json]
"""
import argparse
import copy
import json
import math
import time

import torch

OBS, DIM, SETS, LEVELS = 721, 8, 7, 3
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


def mlp(sizes):
    layers = []
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        layers.append(torch.nn.Linear(a, b))
        if i + 2 < len(sizes):
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers)


def adam(params, lr):
    return torch.optim.Adam(params, lr=lr, betas=(0.9, 0.999), eps=1e-8, weight_decay=0.0)


def apple_batches(batch, count=32):
    # Fresh batches, as in training (one repeated batch is memorised and its gradients go subnormal).
    return [dict(x=torch.rand(batch, OBS) - 0.5,
                 set=torch.randint(0, SETS, (batch,)),
                 level=torch.randint(0, LEVELS, (batch,)),
                 theta=torch.rand(batch, DIM) * 2 - 1) for _ in range(count)]


def discrete_step(batch):
    net = mlp([OBS, 128, 128, SETS * LEVELS])
    opt = adam(net.parameters(), 1e-3)
    data = apple_batches(batch)

    def step(i):
        b = data[i % len(data)]
        out = net(b["x"]).view(batch, SETS, LEVELS)
        logits = out[torch.arange(batch), b["set"]]
        loss = torch.nn.functional.cross_entropy(logits, b["level"])
        opt.zero_grad()
        loss.backward()
        opt.step()
    return step


def continuous_step(batch):
    critic = mlp([OBS + DIM, 128, 128, LEVELS])
    actor = mlp([OBS, 128, 128, 2 * DIM])
    log_alpha = torch.tensor([math.log(0.05)], requires_grad=True)
    critic_opt, actor_opt, alpha_opt = adam(critic.parameters(), 1e-3), adam(actor.parameters(), 3e-4), adam([log_alpha], 3e-3)
    centres = torch.tensor([(i + 0.5) * 2.0 / LEVELS for i in range(LEVELS)])
    target_entropy = -float(DIM)
    data = apple_batches(batch)
    actor_params, critic_params = list(actor.parameters()), list(critic.parameters())

    def step(i):
        b = data[i % len(data)]
        x = b["x"]
        critic_loss = torch.nn.functional.cross_entropy(critic(torch.cat([x, b["theta"]], 1)), b["level"])
        critic_opt.zero_grad()
        critic_loss.backward(inputs=critic_params)
        critic_opt.step()

        alpha = log_alpha.exp().detach()
        out = actor(x)
        mean, raw = out[:, :DIM], torch.tanh(out[:, DIM:])
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (raw + 1)
        noise = torch.randn(batch, DIM)
        action = torch.tanh(mean + log_std.exp() * noise)
        gauss = -0.5 * noise ** 2 - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = (gauss - torch.log(1 - action ** 2 + 1e-6)).sum(1)
        p = torch.softmax(critic(torch.cat([x, action], 1)), 1)
        f = (p * centres).sum(1)
        actor_loss = (alpha * log_prob - f).mean()
        actor_opt.zero_grad()
        actor_loss.backward(inputs=actor_params)
        actor_opt.step()

        alpha_loss = -(log_alpha * (log_prob.detach() + target_entropy)).mean()
        alpha_opt.zero_grad()
        alpha_loss.backward()
        alpha_opt.step()
    return step


def td3_step(batch):
    hidden, policy_delay, tau, policy_noise, noise_clip = 512, 2, 0.005, 0.2, 0.5
    actor = mlp([OBS, hidden, hidden, DIM])
    q1, q2 = mlp([OBS + DIM, hidden, hidden, 1]), mlp([OBS + DIM, hidden, hidden, 1])
    targets = [(net, copy.deepcopy(net).requires_grad_(False)) for net in (actor, q1, q2)]
    target_actor, target_q1, target_q2 = (t for _, t in targets)
    actor_params, critic_params = list(actor.parameters()), list(q1.parameters()) + list(q2.parameters())
    actor_opt, critic_opt = adam(actor_params, 1e-5), adam(critic_params, 2e-5)
    data = [dict(s=torch.rand(batch, OBS) - 0.5, a=torch.rand(batch, DIM) * 2 - 1, r=torch.rand(batch, 1) * 2 - 1,
                 s2=torch.rand(batch, OBS) - 0.5, d=torch.full((batch, 1), 0.95 ** 4)) for _ in range(16)]
    pairs = [(t, p) for net, target in targets for t, p in zip(target.parameters(), net.parameters())]
    steps = [0]

    def step(i):
        b = data[i % len(data)]
        with torch.no_grad():
            noise = (torch.randn(batch, DIM) * policy_noise).clamp(-noise_clip, noise_clip)
            a2 = (torch.tanh(target_actor(b["s2"])) + noise).clamp(-1, 1)
            sa2 = torch.cat([b["s2"], a2], 1)
            y = b["r"] + b["d"] * torch.minimum(target_q1(sa2), target_q2(sa2))
        sa = torch.cat([b["s"], b["a"]], 1)
        critic_loss = torch.nn.functional.mse_loss(q1(sa), y) + torch.nn.functional.mse_loss(q2(sa), y)
        critic_opt.zero_grad()
        critic_loss.backward(inputs=critic_params)
        critic_opt.step()
        steps[0] += 1
        if steps[0] % policy_delay == 0:
            pi = torch.tanh(actor(b["s"]))
            actor_loss = -q1(torch.cat([b["s"], pi], 1)).mean()
            actor_opt.zero_grad()
            actor_loss.backward(inputs=actor_params)
            actor_opt.step()
            with torch.no_grad():
                for t, p in pairs:
                    t.mul_(1 - tau).add_(p, alpha=tau)
    return step


def rate(step, seconds):
    for i in range(10):
        step(i)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step(n)
        n += 1
    return n / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--repeats", type=int, default=1, help="report the best of this many passes")
    ap.add_argument("--only", default="disc,cont,td3")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    makers = {"disc": discrete_step, "cont": continuous_step, "td3": td3_step}
    report = {"torch": torch.__version__, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
              "threads": torch.get_num_threads(), "batch": args.batch}
    for name in args.only.split(","):
        step = makers[name](args.batch)
        passes = [rate(step, args.seconds) for _ in range(args.repeats)]
        report[f"update_steps_per_s_{name}"] = max(passes)
        report[f"update_steps_per_s_{name}_passes"] = passes
    if args.json:
        print(json.dumps(report))
    else:
        print(f"pytorch {report['torch']} ({report['cpu_capability']}, {report['threads']} thread), batch {args.batch}:")
        for name in args.only.split(","):
            passes = report[f"update_steps_per_s_{name}_passes"]
            print(f"  {name:4} {max(passes):7.1f} steps/s  (best of {len(passes)}: {', '.join(f'{p:.1f}' for p in passes)})")


if __name__ == "__main__":
    main()
