"""Grasp trials after the paper's protocol: one harness (:mod:`.harness`), grasp sources as
plug-ins (:mod:`.sources`, the oracle in :mod:`.oracle`), reports (:mod:`.report`).
"""
