"""A leaderboard submission: the scikit-learn classifier of sklearn_classifier.py trained on each fold of
bimacs-sim-mini-v2 through bimanual_bench.submission (the metadata checked before training; per fold: train, test
predictions, validation scores, online latency, each fold saved as it is done), then
submitted (here into a temporary leaderboard folder). Run: python examples/submission.py"""

import tempfile

from sklearn_classifier import SklearnAgent

import bimanual_bench
from bimanual_bench.leaderboard import submit
from bimanual_bench.submission import run_folds

dataset = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
meta = dict(
    method="Logistic regression on hand relations (example)",
    description="examples/sklearn_classifier.py: scikit-learn logistic regression, one model per fold.",
    code="examples/sklearn_classifier.py",
    inputs={"symbolic_relations": True, **dict.fromkeys(("boxes_3d", "poses", "rgb", "external_pretrained"), False)},
    parameters=16 * 16 * 14 + 14,  # at most: set from the trained models below
    seeds=list(range(1, 7)),  # HandSamples(..., seed=fold)
)
models = []


def train(dataset, fold):  # the fold's training recordings only (HandSamples of split "train")
    models.append(SklearnAgent(dataset, fold))
    return models[-1]


with tempfile.TemporaryDirectory() as tmp:
    # check_meta runs first: a bad field fails here, before any training; validation and latency come from the run
    run = run_folds(train, dataset, meta=meta, out=f"{tmp}/folds", progress=False)
    meta["parameters"] = max(m.clf.coef_.size + m.clf.intercept_.size for m in models)
    sub = run.submission(meta, f"{tmp}/sklearn.npz")
    entry = submit(sub.predictions, sub.meta, leaderboard=f"{tmp}/leaderboards", entry="sklearn-example")
    print(f"submitted {entry.path.name}: top-1 macro F1 {entry.scores['top1_macro_f1']:.3f}")
