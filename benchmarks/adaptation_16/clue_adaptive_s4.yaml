method: clue_adaptive
adaptation: {strength: 4.0}
