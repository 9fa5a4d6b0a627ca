"""The Mission Interface (seed §5.1): a local web page where a scientist picks the sites on the
terrain's Red-Orange-Green map and saves them back to the mission file.

:mod:`.editor` edits a mission's ``sites:`` keeping comments and layout; :mod:`.terrain` draws the
map; :mod:`.planning` previews the ring with the ground planner; :mod:`.server` and :mod:`.page`
serve it; :mod:`.cli` registers ``nkauto mission-ui``. See docs/mission-ui.md.
"""
