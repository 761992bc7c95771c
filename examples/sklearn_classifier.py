"""A scikit-learn classifier on the benchmark: logistic regression on the hand's relations to each object class,
trained on fold 1 of bimacs-sim-mini-v2 (bimanual_bench.torch.HandSamples: the paper's training samples), evaluated
on fold 1's test subject and scored. Run: python examples/sklearn_classifier.py"""

import numpy as np
from sklearn.linear_model import LogisticRegression

import bimanual_bench
from bimanual_bench import vocab
from bimanual_bench.env import both_hands
from bimanual_bench.scoring import score
from bimanual_bench.torch import HandSamples


def features(batch):
    """Per graph [16 x 16]: the relation bits of the hand's edges to each object class, anywhere in the window."""
    x = np.zeros((batch.num_graphs, 16, 16), np.float32)
    hand = batch.node_class[batch.senders] == vocab.OBJECT_ID["RightHand"]  # left hands: their mirrored graphs
    np.add.at(x, (batch.edge_graph()[hand], batch.node_class[batch.receivers[hand]]), batch.edge_features()[hand])
    return (x.reshape(len(x), -1) > 0).astype(np.float32)  # which relations, not how many frames


class SklearnAgent:
    window = 3  # frames of context the environment gives each observation

    def __init__(self, dataset, fold):
        train = HandSamples(dataset, fold, window=self.window, seed=fold)
        self.clf = LogisticRegression(max_iter=200).fit(features(train.batch(train.samples)), train.samples.labels)

    def act_batch(self, observations, infos):  # both hands of every frame: [T, 2, 14]
        scores = np.zeros((2 * len(observations), vocab.NUM_ACTIONS), np.float32)
        scores[:, self.clf.classes_] = self.clf.predict_proba(features(both_hands(observations)))
        return scores.reshape(-1, 2, vocab.NUM_ACTIONS)

    def act(self, observation, info):
        return self.act_batch([observation], [info])[0]


if __name__ == "__main__":
    dataset = bimanual_bench.load_dataset("bimacs-sim-mini-v2", progress=False)
    result = bimanual_bench.evaluate(SklearnAgent(dataset, 1), dataset, folds=[1], batched=True, progress=False)
    report = score(result.predictions, dataset, folds=[1])
    print(f"sklearn fold 1: top-1 macro F1 {report.top1['macro']['f1']:.3f}, top-3 {report.top3['macro']['f1']:.3f}")
