"""nkauto.mission_ui"""
