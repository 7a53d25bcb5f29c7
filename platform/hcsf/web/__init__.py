"""The local web app: the experimenter's dashboard and the participant's questionnaire tablet."""
