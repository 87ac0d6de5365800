//! The command line's names for the library's option enums (the library itself knows
//! nothing of clap).

use clap::builder::PossibleValue;
use clap::ValueEnum;

use crate::models::retriever::train::network::LossOn;
use crate::models::video_features::ClsPolicy;

/// `--video-cls`.
impl ValueEnum for ClsPolicy {
    fn value_variants<'a>() -> &'a [Self] {
        &[Self::Keep, Self::Drop, Self::Config]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(match self {
            Self::Keep => PossibleValue::new("keep"),
            Self::Drop => PossibleValue::new("drop"),
            Self::Config => PossibleValue::new("config").help(
                "As the config's feature selection says (`vision_feature_select_strategy`, \
                 `mm_vision_select_feature`), which upstream applies to images only",
            ),
        })
    }
}

/// `--loss-on`.
impl ValueEnum for LossOn {
    fn value_variants<'a>() -> &'a [Self] {
        &[Self::Normalised, Self::Raw]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(match self {
            Self::Normalised => PossibleValue::new("normalised").help(
                "The L2-normalised embedding (the retriever's output, compared by cosine at retrieval time): the default",
            ),
            Self::Raw => PossibleValue::new("raw").help(
                "The last Linear layer's output before normalisation, as RAG-Driver's `retrieval/train.py` does \
                 (its `MLP.forward` feeds the raw output to the loss)",
            ),
        })
    }
}
