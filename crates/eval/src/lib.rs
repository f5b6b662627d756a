//! CLEAR MOT evaluation of tracks against ground truth
