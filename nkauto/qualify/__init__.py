"""nkauto.qualify"""
