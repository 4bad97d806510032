#!/usr/bin/env python3
"""Write tests/fixtures/nn/torch.json: PyTorch's numbers for the layers of agents/src/nn.

For an MLP (ReLU hidden, identity out; and ELU hidden, tanh out), an LSTM over a sequence and a
GRU cell, the file holds the weights, the inputs, the outputs, the gradients of a loss with
respect to every parameter and every input, and the parameters after one and two Adam steps
(and one RMSprop step for the first MLP). agents/tests/integration/nn_torch.rs compares our layers with
these to 1e-5 relative. Needs only `torch` (CPU) from pip; never run by the build or the tests:

    python3 -m venv /tmp/torchvenv
    /tmp/torchvenv/bin/pip install -r tools/requirements-nn-fixtures.txt
    /tmp/torchvenv/bin/python tools/make_nn_fixtures.py
"""
import json
import pathlib

import torch

torch.manual_seed(0)
torch.set_default_dtype(torch.float32)
OUT = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "nn" / "torch.json"


def lst(t):
    return t.detach().tolist()


def mlp_case(sizes, hidden, output, loss_name):
    acts = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh, "elu": torch.nn.ELU, "identity": torch.nn.Identity}
    layers = []
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        layers.append(torch.nn.Linear(a, b))
        layers.append(acts[hidden if i + 2 < len(sizes) else output]())
    net = torch.nn.Sequential(*layers)
    linears = [m for m in net if isinstance(m, torch.nn.Linear)]
    x = torch.randn(8, sizes[0], requires_grad=True)
    y = torch.randn(8, sizes[-1])
    case = {
        "sizes": sizes,
        "hidden": hidden,
        "output": output,
        "loss": loss_name,
        "weights": [[lst(l.weight), lst(l.bias)] for l in linears],
        "x": lst(x),
        "y": lst(y),
    }
    out = net(x)
    loss = torch.nn.functional.mse_loss(out, y) if loss_name == "mse" else torch.nn.functional.huber_loss(out, y)
    loss.backward()
    case["out"] = lst(out)
    case["loss_value"] = loss.item()
    case["grad_x"] = lst(x.grad)
    case["grads"] = [[lst(l.weight.grad), lst(l.bias.grad)] for l in linears]
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    opt.step()
    case["after_adam_1"] = [[lst(l.weight), lst(l.bias)] for l in linears]
    # a second step with the same gradients (bias correction at t = 2)
    opt.step()
    case["after_adam_2"] = [[lst(l.weight), lst(l.bias)] for l in linears]
    return case, net, linears


def rmsprop_case(sizes):
    case, net, linears = mlp_case(sizes, "relu", "identity", "mse")
    for l, (w, b) in zip(linears, case["weights"]):
        with torch.no_grad():
            l.weight.copy_(torch.tensor(w))
            l.bias.copy_(torch.tensor(b))
    opt = torch.optim.RMSprop(net.parameters(), lr=1e-2, alpha=0.99, eps=1e-5)
    opt.step()  # the gradients are still those of the loss at the original weights
    case["after_rmsprop_1"] = [[lst(l.weight), lst(l.bias)] for l in linears]
    norm = torch.nn.utils.clip_grad_norm_(net.parameters(), 0.5)
    case["grad_norm"] = norm.item()
    case["clipped_grads"] = [[lst(l.weight.grad), lst(l.bias.grad)] for l in linears]
    return case


def lstm_case(inputs=5, hidden=8, steps=6, batch=3):
    lstm = torch.nn.LSTM(inputs, hidden)
    xs = torch.randn(steps, batch, inputs, requires_grad=True)
    direction = torch.randn(steps, batch, hidden)
    case = {
        "inputs": inputs,
        "hidden": hidden,
        "w_ih": lst(lstm.weight_ih_l0),
        "w_hh": lst(lstm.weight_hh_l0),
        "b_ih": lst(lstm.bias_ih_l0),
        "b_hh": lst(lstm.bias_hh_l0),
        "xs": lst(xs),
        "direction": lst(direction),
    }
    out, _ = lstm(xs)
    loss = (out * direction).sum()
    loss.backward()
    case["outputs"] = lst(out)
    case["grad_xs"] = lst(xs.grad)
    case["grad_w_ih"] = lst(lstm.weight_ih_l0.grad)
    case["grad_w_hh"] = lst(lstm.weight_hh_l0.grad)
    case["grad_b_ih"] = lst(lstm.bias_ih_l0.grad)
    case["grad_b_hh"] = lst(lstm.bias_hh_l0.grad)
    opt = torch.optim.Adam(lstm.parameters(), lr=1e-2)
    opt.step()
    case["after_adam_w_ih"] = lst(lstm.weight_ih_l0)
    case["after_adam_b_hh"] = lst(lstm.bias_hh_l0)
    return case


def gru_case(inputs=4, hidden=6, batch=3):
    cell = torch.nn.GRUCell(inputs, hidden)
    x = torch.randn(batch, inputs, requires_grad=True)
    h = torch.randn(batch, hidden, requires_grad=True)
    direction = torch.randn(batch, hidden)
    case = {
        "w_ih": lst(cell.weight_ih),
        "w_hh": lst(cell.weight_hh),
        "b_ih": lst(cell.bias_ih),
        "b_hh": lst(cell.bias_hh),
        "x": lst(x),
        "h": lst(h),
        "direction": lst(direction),
    }
    out = cell(x, h)
    (out * direction).sum().backward()
    case["out"] = lst(out)
    case["grad_x"] = lst(x.grad)
    case["grad_h"] = lst(h.grad)
    case["grad_w_ih"] = lst(cell.weight_ih.grad)
    case["grad_w_hh"] = lst(cell.weight_hh.grad)
    case["grad_b_hh"] = lst(cell.bias_hh.grad)
    return case


def cross_entropy_case():
    logits = torch.randn(5, 6, requires_grad=True)
    targets = torch.tensor([0, 3, 5, 1, 1])
    loss = torch.nn.functional.cross_entropy(logits, targets)
    loss.backward()
    return {"logits": lst(logits), "targets": targets.tolist(), "loss": loss.item(), "grad": lst(logits.grad)}


fixtures = {
    "torch_version": torch.__version__,
    "mlp_relu_mse": mlp_case([6, 16, 16, 4], "relu", "identity", "mse")[0],
    "mlp_elu_tanh_huber": mlp_case([5, 12, 3], "elu", "tanh", "huber")[0],
    "mlp_rmsprop": rmsprop_case([4, 8, 2]),
    "lstm": lstm_case(),
    "gru": gru_case(),
    "cross_entropy": cross_entropy_case(),
}
OUT.parent.mkdir(parents=True, exist_ok=True)
tmp = OUT.with_suffix(".json.tmp")
tmp.write_text(json.dumps(fixtures, indent=None))
tmp.replace(OUT)
print(f"wrote {OUT} (torch {torch.__version__})")
