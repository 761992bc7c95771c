"""The feature pipeline's geometric stages: stage 2 (depth to 3D boxes) and stage 3 (spatial relations)."""
