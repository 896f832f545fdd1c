"""What a run shows its reader: the report (Markdown and HTML) and its figures.
"""
