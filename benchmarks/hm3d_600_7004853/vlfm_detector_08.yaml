# VLFM with its YOLOv7 COCO-class threshold (0.8) applied to our simulated detector's
# confidences, instead of the preset's GroundingDINO threshold (0.4): a sensitivity run
# for the one peer setting with no agreed equivalent on our detector (docs/peers.md).
method: vlfm
exploration:
  navigation:
    stopping:
      detection_confidence: 0.8
