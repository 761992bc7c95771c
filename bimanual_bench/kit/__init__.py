"""The KIT Bimanual Actions on-disk format: paths, metadata, labels and per-frame JSON (read and write).

The reader and writer follow the dataset's *Data Formats Manual* to the letter (see each module's docstring):

- :mod:`.paths` — the four stores and where each file lives; listing recordings and frames.
- :mod:`.labels` — ground-truth key-frame arrays ⇄ per-frame labels, and the known null-label fixes.
- :mod:`.objects` — ``3d_objects`` and ``spatial_relations`` frames.
- :mod:`.detections` — ``2d_objects``, ``body_pose`` and ``hand_pose`` frames.
- :mod:`.metadata` — ``metadata.csv`` and ``bimacs_rgbd_data_cam_norm.json``.
- :mod:`.recording_io` — a whole recording ⇄ :class:`bimanual_bench.recording.Recording`.
- :mod:`.dataset_io` — every recording of a KIT root (the real dataset, ``bimacs-v1``): the one tree reader,
  strict or (``strict=False``) leaving out what is incomplete.
- :mod:`.download` / :mod:`.prepare` — fetching the archives (resumable, hash-checked) and reading a whole
  (possibly partial) tree with an anomaly report.
- :mod:`.cli` / :mod:`.download_cli` — ``bimanual-bench kit inspect`` and ``download``.

``kit/`` is a format library: it imports nothing of the package but itself and the low-level modules
:mod:`bimanual_bench.vocab`, :mod:`bimanual_bench.errors`, :mod:`bimanual_bench.atomic`, :mod:`bimanual_bench.recording`
and :mod:`bimanual_bench.perception.relations` (``tests/test_imports.py`` checks it). Filling the dataset cache
(``bimanual-bench prepare``) is the dataset layer's: :func:`bimanual_bench.data.prepare`.

Every bad input raises :class:`bimanual_bench.errors.KitFormatError` naming the file, the frame and the field.
"""

from __future__ import annotations

from .dataset_io import read_dataset
from .detections import (
    BODY_25_JOINTS,
    HAND_JOINTS,
    Objects2DFrame,
    PoseFrame,
    objects_2d_frame_to_json,
    parse_body_pose_frame,
    parse_hand_pose_frame,
    parse_objects_2d_frame,
    parse_pose_frame,
    pose_frame_to_json,
    read_body_pose,
    read_body_pose_frame,
    read_hand_pose,
    read_hand_pose_frame,
    read_objects_2d,
    read_objects_2d_frame,
    write_body_pose,
    write_body_pose_frame,
    write_hand_pose,
    write_hand_pose_frame,
    write_objects_2d,
    write_objects_2d_frame,
)
from .jsonfiles import dump_frame_json, error_kind, load_json, write_frame_json
from .labels import (
    KNOWN_LABEL_FIXES,
    LABEL_FIXES_VERSION,
    UNLABELLED,
    apply_label_fixes,
    decode_labels,
    encode_labels,
    labels_to_json,
    read_labels,
    validate_keyframes,
    write_labels,
)
from .metadata import (
    CAM_NORM_FIELDS,
    cam_norm_for,
    default_metadata,
    metadata_to_csv,
    parse_metadata,
    read_cam_norm,
    read_metadata,
    validate_cam_norm,
    write_cam_norm,
    write_metadata,
)
from .objects import (
    BOX_FIELDS,
    ObjectsFrame,
    objects_frame_to_json,
    parse_objects_frame,
    read_objects_frame,
    read_relations_frame,
    write_objects_frame,
    write_relations_frame,
)
from .paths import (
    CAM_NORM_FILE,
    DERIVED_DIR,
    GROUND_TRUTH_DIR,
    MODALITIES,
    RGBD_DIR,
    STORES,
    cam_norm_path,
    depth_frame_path,
    derived_dir,
    derived_frame_path,
    ground_truth_path,
    list_frames,
    list_recordings,
    metadata_path,
    rgb_frame_path,
    rgbd_frame_path,
)
from .recording_io import objects_frame, read_recording, summarize_skipped, write_recording

__all__ = [
    "BODY_25_JOINTS",
    "BOX_FIELDS",
    "CAM_NORM_FIELDS",
    "CAM_NORM_FILE",
    "DERIVED_DIR",
    "GROUND_TRUTH_DIR",
    "HAND_JOINTS",
    "KNOWN_LABEL_FIXES",
    "LABEL_FIXES_VERSION",
    "MODALITIES",
    "RGBD_DIR",
    "STORES",
    "UNLABELLED",
    "Objects2DFrame",
    "ObjectsFrame",
    "PoseFrame",
    "apply_label_fixes",
    "cam_norm_for",
    "cam_norm_path",
    "decode_labels",
    "default_metadata",
    "depth_frame_path",
    "derived_dir",
    "derived_frame_path",
    "dump_frame_json",
    "encode_labels",
    "error_kind",
    "ground_truth_path",
    "labels_to_json",
    "list_frames",
    "list_recordings",
    "load_json",
    "metadata_path",
    "metadata_to_csv",
    "objects_2d_frame_to_json",
    "objects_frame",
    "objects_frame_to_json",
    "parse_body_pose_frame",
    "parse_hand_pose_frame",
    "parse_metadata",
    "parse_objects_2d_frame",
    "parse_objects_frame",
    "parse_pose_frame",
    "pose_frame_to_json",
    "read_body_pose",
    "read_body_pose_frame",
    "read_cam_norm",
    "read_dataset",
    "read_hand_pose",
    "read_hand_pose_frame",
    "read_labels",
    "read_metadata",
    "read_objects_2d",
    "read_objects_2d_frame",
    "read_objects_frame",
    "read_recording",
    "read_relations_frame",
    "rgb_frame_path",
    "rgbd_frame_path",
    "summarize_skipped",
    "validate_cam_norm",
    "validate_keyframes",
    "write_body_pose",
    "write_body_pose_frame",
    "write_cam_norm",
    "write_frame_json",
    "write_hand_pose",
    "write_hand_pose_frame",
    "write_labels",
    "write_metadata",
    "write_objects_2d",
    "write_objects_2d_frame",
    "write_objects_frame",
    "write_recording",
    "write_relations_frame",
]
