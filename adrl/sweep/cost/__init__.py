"""What a sweep costs, before it runs (no Ray).

``plan`` (the plan printed before a sweep: trials, env steps, an ETA from a probe of the
unit costs), ``probe_cache`` (those probe costs kept between plans) and ``schedule`` (pure:
segment costs, longest-first packing, and a simulator of the race's rounds on N workers).
"""
