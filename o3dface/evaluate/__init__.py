"""Evaluation commands: measured figures against ground truth (never pass/fail timings).

    o3dface evaluate tracking   o3dface.evaluate.tracking: the tracker on a recording with truth
    o3dface evaluate quality    o3dface.evaluate.quality: retargeting error of every method
"""
