"""nkauto.link"""
