"""Key, mouse and camera conventions of the VPT recorder (``run_inverse_dynamics_model.py``)."""

KEYBOARD_TO_ENV = {
    "key.keyboard.w": "forward", "key.keyboard.s": "back", "key.keyboard.a": "left", "key.keyboard.d": "right",
    "key.keyboard.space": "jump", "key.keyboard.left.shift": "sneak", "key.keyboard.left.control": "sprint",
    "key.keyboard.q": "drop", "key.keyboard.e": "inventory",
    **{f"key.keyboard.{i}": f"hotbar.{i}" for i in range(1, 10)},
}
#: keys the recorder logs that the 20-key env action has no slot for (ESC, swapHands).
IGNORED_KEYS = {"key.keyboard.escape", "key.keyboard.f"}
MOUSE_BUTTON_TO_ENV = {0: "attack", 1: "use"}  # 2 = pickItem has no env slot
CAMERA_DEGREES_PER_COUNT = 360.0 / 2400.0       # 0.15 deg per mouse count
RECORDER_SCREEN_HEIGHT = 720                    # mouse.x / mouse.y are in 1280x720 screen pixels
FRAME_SIZE = (640, 360)                         # (width, height) of the mp4
FPS = 20
