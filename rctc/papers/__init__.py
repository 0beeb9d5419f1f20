"""Everything specific to one paper lives here, one subpackage per paper.
"""
