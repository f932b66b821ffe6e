//! Errors of the environment API: every message says what is wrong and how to fix it.

/// What went wrong when building or stepping an environment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The scenario name is not one of the twelve.
    #[error("unknown scenario `{0}`; valid scenarios: {valid}", valid = crate::ScenarioKind::NAMES.join(", "))]
    UnknownScenario(String),
    /// A scenario that exists in mpe2 only, asked for in the openai flavour.
    #[error("{0} has no openai flavour: the original openai/multiagent-particle-envs code has no such scenario (mpe2 added it); use the mpe2 flavour")]
    NoOpenAiScenario(String),
    /// The flavour name is not `mpe2` or `openai`.
    #[error("unknown flavour `{0}`; valid flavours: mpe2, openai")]
    UnknownFlavour(String),
    /// A constructor argument the scenario does not take.
    #[error("{scenario} ({flavour}) takes no argument `{key}`; valid arguments: {valid}")]
    UnknownArgument {
        /// Scenario name.
        scenario: String,
        /// Flavour name.
        flavour: String,
        /// The argument given.
        key: String,
        /// The arguments that scenario takes.
        valid: String,
    },
    /// An argument whose value is malformed or out of range.
    #[error("bad value for `{key}`: {message}")]
    BadArgument {
        /// Argument name.
        key: String,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// `step` got a number of actions different from the number of agents.
    #[error("expected {expected} actions (one per agent: {agents}), got {got}")]
    WrongAgentCount {
        /// Number of agents.
        expected: usize,
        /// Number of actions given.
        got: usize,
        /// Agent names in order.
        agents: String,
    },
    /// A named action for an agent that does not exist, or a missing agent.
    #[error("{0}")]
    AgentNames(String),
    /// A flat action or observation buffer of the wrong length.
    #[error("{what} buffer has length {got}, expected {expected}")]
    WrongBufferLength {
        /// Which buffer.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// An action vector of the wrong length for its agent.
    #[error(
        "action for {agent} has length {got}, expected {expected} (its action space is {space})"
    )]
    WrongActionLength {
        /// Agent name.
        agent: String,
        /// Expected length.
        expected: usize,
        /// Length given.
        got: usize,
        /// The space, for the message.
        space: String,
    },
    /// A discrete action index outside `0..n`.
    #[error("action {index} for {agent} is out of range: its action space is Discrete({n}), valid indices 0..={max}", max = n - 1)]
    ActionOutOfRange {
        /// Agent name.
        agent: String,
        /// Index given.
        index: usize,
        /// Number of actions.
        n: usize,
    },
    /// A NaN or infinite action component.
    #[error("action for {agent} has a non-finite value {value} at index {index}; actions must be finite numbers")]
    NonFiniteAction {
        /// Agent name.
        agent: String,
        /// Component index.
        index: usize,
        /// The value.
        value: f32,
    },
    /// A discrete action given to a continuous space or the reverse.
    #[error("{agent} takes {expected} actions (its action space is {space}), got a {got} action")]
    WrongActionKind {
        /// Agent name.
        agent: String,
        /// Kind expected.
        expected: &'static str,
        /// Kind given.
        got: &'static str,
        /// The space, for the message.
        space: String,
    },
    /// `step` after the episode ended (truncation or termination).
    #[error("the episode has ended (step {steps} of max_cycles {max_cycles}); call reset() before step()")]
    NeedsReset {
        /// Steps taken in the episode.
        steps: usize,
        /// Episode limit.
        max_cycles: usize,
    },
    /// `step` after the scenario's success condition ended the episode (`terminate_on_success`).
    #[error("the episode has ended: the scenario's success condition held at step {steps} (terminate_on_success); call reset() before step()")]
    Terminated {
        /// Steps taken in the episode.
        steps: usize,
    },
    /// A curriculum stage set on a scenario without a curriculum.
    #[error("{scenario} has no curriculum (mpe2 stages simple_spread and simple_tag only)")]
    NoCurriculum {
        /// The scenario.
        scenario: String,
    },
    /// A world state that does not fit this environment.
    #[error("world state does not fit this environment: {0}")]
    BadState(String),
}
