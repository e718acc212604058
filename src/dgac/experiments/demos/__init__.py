"""Demonstrations: packaging an expert's or a teacher's episodes as a Minari dataset, and the teacher registry."""
