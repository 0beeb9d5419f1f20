"""Ahmed, Mary, Jasim, *Robust Computed Torque Control for Uncertain Robotic Manipulators*:
the transcription of the printed model eq. (37) (:mod:`.eq37`) and the reproduction of
Tables 1-2 / Figures 1-2 (:mod:`.reproduce`).
"""
