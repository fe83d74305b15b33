"""Laying binary masks onto one label map: the canvas and its overlap rule
(:mod:`.canvas`), the scenario of a run (:mod:`.scenario`), the MDP of sequential combination
(:mod:`.mdp`), least-squares policy iteration (:mod:`.lspi`), the policy base class, its
construction and policy files (:mod:`.policy`), what a run lays and with which policy
(:mod:`.plan`), and playing a policy on a frame (:mod:`.play`).
"""
