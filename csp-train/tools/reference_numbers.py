#!/usr/bin/env python3
"""Independent reference numbers for csp-train's unit tests (numpy only, run by hand).

    python3 -m venv /tmp/venv && /tmp/venv/bin/pip install numpy
    /tmp/venv/bin/python csp-train/tools/reference_numbers.py

Each section prints the numbers a Rust test hard-codes; the test names the section.
Everything is float64 and written from the formulas (PyTorch's documented Adam; plain
backpropagation of the SAC critic and actor losses), not from the Rust code.
"""
import numpy as np

np.set_printoptions(precision=10, suppress=False)


def adam():
    # torch.optim.Adam([p], lr=0.1) defaults: betas (0.9, 0.999), eps 1e-8, loss sum(p^2).
    p = np.array([1.0, -2.0])
    m = np.zeros(2)
    v = np.zeros(2)
    lr, b1, b2, eps = 0.1, 0.9, 0.999, 1e-8
    for t in range(1, 4):
        g = 2.0 * p
        m = b1 * m + (1 - b1) * g
        v = b2 * v + (1 - b2) * g * g
        denom = np.sqrt(v) / np.sqrt(1 - b2**t) + eps
        p = p - (lr / (1 - b1**t)) * m / denom
    print("[adam] p after 3 steps:", repr(p))


def weights(rows, cols, k):
    """The deterministic test weights: 0.4 * sin(1.7 i + 0.9 j + k)."""
    i = np.arange(rows)[:, None]
    j = np.arange(cols)[None, :]
    return 0.4 * np.sin(1.7 * i + 0.9 * j + k)


def qnet(k):
    """A Q network 3 -> 5 -> 4 -> 1 with deterministic weights; layer l uses k + l."""
    sizes = [3, 5, 4, 1]
    return [(weights(a, b, k + l), 0.1 * np.cos(np.arange(b) + k + l)) for l, (a, b) in enumerate(zip(sizes, sizes[1:]))]


def forward(net, x):
    hs = [x]
    h = x
    for l, (w, b) in enumerate(net):
        h = h @ w + b
        if l < len(net) - 1:
            h = np.maximum(h, 0.0)
        hs.append(h)
    return h, hs


def backward(net, hs, dout):
    grads = []
    g = dout
    for l in reversed(range(len(net))):
        w, _ = net[l]
        grads.append((hs[l].T @ g, g.sum(0)))
        g = g @ w.T
        if l > 0:
            g = g * (hs[l] > 0)
    grads.reverse()
    return grads, g


def inputs(n, k):
    i = np.arange(n)[:, None]
    j = np.arange(3)[None, :]
    return np.cos(0.7 * i - 1.3 * j + k) * (1.0 + 0.5 * j)


def critic():
    # Critic loss mean((Q1 - y)^2) + mean((Q2 - y)^2) with y = 5 r + (1 - d) 0.99 (minQ' - 0.2 logpi').
    q1, q2, t1, t2 = qnet(0.0), qnet(1.0), qnet(2.0), qnet(3.0)
    n = 6
    x = inputs(n, 0.0)
    xn = inputs(n, 0.5)
    r = np.sin(np.arange(n))[:, None]
    d = (np.arange(n) % 4 == 3).astype(float)[:, None]
    logpi = 0.3 * np.cos(np.arange(n))[:, None]
    qn = np.minimum(forward(t1, xn)[0], forward(t2, xn)[0])
    y = 5.0 * r + (1 - d) * 0.99 * (qn - 0.2 * logpi)
    o1, h1 = forward(q1, x)
    o2, h2 = forward(q2, x)
    loss = np.mean((o1 - y) ** 2) + np.mean((o2 - y) ** 2)
    g1, dx1 = backward(q1, h1, 2 * (o1 - y) / n)
    g2, dx2 = backward(q2, h2, 2 * (o2 - y) / n)
    print("[critic] y:", repr(y[:, 0]))
    print("[critic] loss:", repr(loss))
    print("[critic] dQ1/dW0 row 0:", repr(g1[0][0][0]))
    print("[critic] dQ2/db1:", repr(g2[1][1]))
    print("[critic] dx (Q1 + Q2) col 2:", repr((dx1 + dx2)[:, 2]))
    # Actor: d/dx of -mean(min(Q1, Q2)) (the input gradient the actor's loss uses).
    pick = (o1 <= o2).astype(float)
    _, da1 = backward(q1, h1, -pick / n)
    _, da2 = backward(q2, h2, -(1 - pick) / n)
    print("[actor] d(-mean min Q)/dx col 1:", repr((da1 + da2)[:, 1]))
    print("[actor] -mean min Q:", repr(-np.mean(np.minimum(o1, o2))))


adam()
critic()
