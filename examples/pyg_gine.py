"""A PyTorch Geometric model on the benchmark: GINEConv layers over node and edge features, sum pooling, trained on
fold 1 of bimacs-sim-mini-v2 (HandSamples batches through to_pyg), evaluated through TorchAgent and scored.
Needs the [pyg] extra. Run: python examples/pyg_gine.py"""

import torch
from torch import nn
from torch_geometric.nn import GINEConv, global_add_pool

import bimanual_bench
from bimanual_bench.pyg import to_pyg
from bimanual_bench.scoring import score
from bimanual_bench.torch import HandSamples, TorchAgent


class GINE(nn.Module):
    def __init__(self, hidden=32, layers=2):
        super().__init__()
        self.embed, self.out = nn.Linear(16, hidden), nn.Linear(hidden, 14)
        mlp = [nn.Sequential(nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, hidden)) for _ in range(layers)]
        self.convs = nn.ModuleList(GINEConv(m, edge_dim=16) for m in mlp)

    def forward(self, data):  # a torch_geometric Batch -> logits [num_graphs, 14]
        h = self.embed(data.x)
        for conv in self.convs:
            h = conv(h, data.edge_index, data.edge_attr).relu()
        return self.out(global_add_pool(h, data.batch, size=data.num_graphs))


torch.manual_seed(0)
dataset, window = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False), 4
model = GINE()
optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
for _, batch in zip(range(150), HandSamples(dataset, 1, window=window, seed=0).loader(128, seed=0)):
    loss = nn.functional.cross_entropy(model(data := to_pyg(batch)), data.y)
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
result = bimanual_bench.evaluate(TorchAgent(model, window=window, to_input=to_pyg), dataset, folds=[1], batched=True)
print(f"pyg-gine fold 1: top-1 macro F1 {score(result.predictions, dataset, folds=[1]).top1['macro']['f1']:.3f}")
