"""The one definition of the frames the memories learn (DESIGN.md): 80x60 grey."""

FRAME_SHAPE = (60, 80)                      # (height, width) of a preprocessed grey frame
FRAME_DIM = FRAME_SHAPE[0] * FRAME_SHAPE[1]  # 4800: the length of a memory's vectors
