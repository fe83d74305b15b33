"""3D geometry of a depth frame: back-projected points, normals and the gravity (up)
direction (:mod:`.gravity`), and the dominant planes found by RANSAC (:mod:`.planes`).
"""
