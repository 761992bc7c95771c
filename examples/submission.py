"""A leaderboard submission: the scikit-learn classifier of sklearn_classifier.py trained on each fold of
bimacs-sim-mini-v2, its test predictions of all 6 folds, its validation scores per fold, the runner's online latency,
then make_submission and submit (here into a temporary leaderboard folder). Run: python examples/submission.py"""

import tempfile

from sklearn_classifier import SklearnAgent

import bimanual_bench
from bimanual_bench.leaderboard import make_submission, submit
from bimanual_bench.scoring import recording_scores

dataset = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
predictions, validation = {}, {}
for fold in range(1, 7):
    agent = SklearnAgent(dataset, fold)
    predictions |= bimanual_bench.evaluate(agent, dataset, folds=[fold], batched=True, progress=False).predictions
    val = bimanual_bench.evaluate(agent, dataset, folds=[fold], split="validation", batched=True, progress=False)
    scores = recording_scores(val.predictions, dataset, dataset.fold(fold).validation)
    validation[str(fold)] = {k: scores[k] for k in ("top1_macro_f1", "top3_macro_f1")}
online = bimanual_bench.evaluate(agent, dataset, folds=[6], recordings=dataset.fold(6).test[:1], progress=False)
meta = dict(
    method="Logistic regression on hand relations (example)",
    description="examples/sklearn_classifier.py: scikit-learn logistic regression, one model per fold.",
    code="examples/sklearn_classifier.py",
    inputs={"symbolic_relations": True, **dict.fromkeys(("boxes_3d", "poses", "rgb", "external_pretrained"), False)},
    parameters=int(agent.clf.coef_.size + agent.clf.intercept_.size),
    seeds=list(range(1, 7)),  # HandSamples(..., seed=fold)
    validation=validation,
    latency_ms_median=online.latency_ms_median,  # the runner's, frame by frame
    latency_ms_p95=online.latency_ms_p95,
)
with tempfile.TemporaryDirectory() as tmp:
    sub = make_submission(predictions, meta, f"{tmp}/sklearn.npz", dataset=dataset)
    entry = submit(sub.predictions, sub.meta, leaderboard=f"{tmp}/leaderboards", entry="sklearn-example")
    print(f"submitted {entry.path.name}: top-1 macro F1 {entry.scores['top1_macro_f1']:.3f}")
